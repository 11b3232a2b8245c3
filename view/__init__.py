"""The operator's view: a read-only web page of a run, live or replayed (view/README.md)."""
