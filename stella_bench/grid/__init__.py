"""The plugin grid: the plugin base classes and specs, the registries, the tasks a worker runs, the
runner and its executors, and the results store.

Imports `stella_bench.data` and `stella_bench.formats` below it, never the reports or the CLI."""
