"""The PCG benchmark (``benchmarks/bench.py``) and its parts.

harness : timing, medians, peak memory, one subprocess per case.
cases : the examples, requests and tunnels benchmarked.
baselines : the naive paths the project replaced (with naive_search, the previous search).
report : tables and results.json.
sections_pipeline, sections_cells, sections_plans : the sections (1-3b, 4a/b/c/f, 4d/e/g), each
    with the workers its cases run in.
run : the command line.
"""
