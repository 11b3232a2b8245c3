"""Small helpers that every level needs, in one place: angle wrapping
(`common.angles`), the repository root and its TOML files with errors that
name the file and the key (`common.config`). No level imports another level;
each may import this package (and `bridge`)."""
