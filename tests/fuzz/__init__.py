"""The input-fuzzing harness: a catalogue of every public entry point with an independent
specification of its valid arguments, Hypothesis strategies that draw good and bad values, and the
classification of what a call does with them.

``scripts/reliability.py`` runs it and prints the table (docs/reliability.md); ``tests/test_properties.py``
runs the same catalogue as property tests. It lives under tests/ because it depends on Hypothesis (a
test extra) and covers warpdem, envs and the CLI (nothing in warpdem imports upward).

Each entry point (:class:`~fuzz.outcomes.Entry`) is called with one argument varied at a time, the
others at a valid baseline; the specification (:mod:`fuzz.strategies`, in the catalogue modules, not
the code under test) says whether the value is valid, and :func:`~fuzz.outcomes.run_case` classifies
the outcome as

- ``accepted-valid``: a valid input accepted;
- ``refused-clearly``: an invalid input refused with ValueError (or a warpdem error, or, for the
  command line, an exit with a message) that names the argument;
- ``silent``: an invalid input accepted (a silent coercion);
- ``wrong-type``: an exception other than ValueError (TypeError, IndexError, ...);
- ``unnamed``: a ValueError whose message does not name the argument;
- ``refused-valid``: a valid input refused;
- ``hang``: a call that ran past the time limit;
- ``crash``: the process running the entry point died (:func:`~fuzz.outcomes.explore_isolated` runs
  each entry point in a forked child);
- ``oracle-error``: the specification itself failed on the value.

Modules: :mod:`fuzz.outcomes` (the classes, the records, running and classifying),
:mod:`fuzz.strategies` (value predicates and strategies), :mod:`fuzz.fixtures` (the valid objects the
calls need), :mod:`fuzz.catalogue_engine` (materials, shapes, walls, factories, the scene),
:mod:`fuzz.catalogue_simulation` (the simulation, its methods, the measurement) and
:mod:`fuzz.catalogue_runs` (the scenario functions, the envs and the CLI, cut short by stubs where a
run would start) and :mod:`fuzz.catalogue_commands` (preset variants and the command lines' outputs,
limits and overrides).
"""

from __future__ import annotations

from .catalogue_commands import command_entries
from .catalogue_engine import model_entries
from .catalogue_runs import fake_results, run_entries
from .catalogue_simulation import simulation_entries
from .fixtures import fixtures
from .outcomes import BAD, CLASSES, GOOD, Arg, Case, Entry, Outcome, explore, explore_isolated, run_case

__all__ = ["BAD", "CLASSES", "GOOD", "Arg", "Case", "Entry", "Outcome", "catalogue", "explore", "explore_isolated",
           "fake_results", "fixtures", "run_case"]


def catalogue() -> list[Entry]:
    """Every entry point with its arguments' specifications, in the table's order."""
    return model_entries() + simulation_entries() + run_entries() + command_entries()
