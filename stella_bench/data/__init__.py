"""The data model and its files, the ground floor of the core: the event stream, the table schemas,
sequence files and data sets, track files, and the atomic, pickle-free writing they share.

Imports nothing of the core but its root (`stella_bench.errors`, `_validation`, `_version`)."""
