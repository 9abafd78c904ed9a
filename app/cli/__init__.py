"""The `pushlab` command line: one module per subcommand (app/cli/run.py, serve.py, sweep.py,
compare.py, envelope.py, bench.py), shared argument types in args.py, the parser in main.py."""

from app.cli.main import main

__all__ = ["main"]
