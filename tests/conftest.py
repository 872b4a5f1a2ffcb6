"""Test-suite options: ``--reverse`` runs the collected tests in reverse order.

A test must mean the same thing whatever ran before it in the process (PARDISO's state, the
thread count, caches): ``pytest -q`` and ``pytest -q --reverse`` must both pass.
"""

from __future__ import annotations


def pytest_addoption(parser):
    parser.addoption("--reverse", action="store_true", default=False,
                     help="run the collected tests in reverse order (an order-dependence check)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--reverse"):
        items.reverse()
