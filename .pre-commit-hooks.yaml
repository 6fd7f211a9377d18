# pre-commit hooks of this repository (https://pre-commit.com): a design repository adds
#   - repo: <this repository's URL>
#     rev: <a tag or commit>
#     hooks: [{id: pcg-check}]
# to its .pre-commit-config.yaml (docs/ci.md). A commit that adds or changes a design that is
# not traversable (or invalid, or undecided) fails with pcg check's lines.
- id: pcg-check
  name: pcg check (tunnel designs are traversable)
  description: >-
    plan every staged design (*.tunnel.json, and *.dxf drawings: a staged sidecar
    NAME.tunnel.json of NAME.tunnel.dxf checks its drawing) with pcg check; fails unless all
    are traversable
  entry: pcg check
  language: python
  files: (?i)\.(tunnel\.json|dxf)$
  require_serial: true
