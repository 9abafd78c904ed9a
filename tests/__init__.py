"""pushlab's test suite: a package, so that its modules import its helpers as
``tests.helpers`` (and ``tests.oracles``); the code under test comes from the installed
pushlab (``pip install -e .``, which tests/run.sh does)."""
