"""Around the planner: the pcg command (cli.py), settings, api/, archive/, jobs/, executors/."""
