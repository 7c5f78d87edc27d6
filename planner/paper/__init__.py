"""The paper's experiments: figures 2-8 and the claims table (`reproduce-paper`).

`experiments` defines the settings, the paired runs and their resumable chunks;
`figures` draws them. The mission pipeline never imports this package.
"""
