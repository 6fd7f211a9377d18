"""Output formats of a plan, used by the CLI without any service: MCAP archive, SVG, HTML view."""
