"""What a call's outcome is: the classes, the records of a call (:class:`Case`, :class:`Arg`,
:class:`Entry`, :class:`Outcome`) and the running of calls, each under a time limit
(:func:`run_case`), by Hypothesis (:func:`explore`) and in a forked child (:func:`explore_isolated`).
The classes are described in :mod:`fuzz`."""

from __future__ import annotations

import contextlib
import io
import json
import os
import select
import signal
import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

from warpdem.errors import WarpDemError

__all__ = ["BAD", "CLASSES", "GOOD", "Accepted", "Arg", "Case", "Entry", "Outcome", "Timeout", "explore",
           "explore_isolated", "kwargs_call", "run_case", "time_limit", "warnings_off"]

GOOD = ("accepted-valid", "refused-clearly")
BAD = ("silent", "wrong-type", "unnamed", "refused-valid", "hang", "crash", "oracle-error")
CLASSES = GOOD + BAD


class Accepted(Exception):
    """Raised by a stub where a valid call would start simulating: the call was accepted."""


class Timeout(BaseException):
    """A call ran past the time limit."""


@dataclass
class Case:
    """One call: ``arg`` given ``value``, the others at the baseline."""

    entry: str
    arg: str
    value: Any

    def __repr__(self) -> str:
        text = repr(self.value)
        return f"{self.entry}({self.arg}={text if len(text) < 100 else text[:97] + '...'})"


@dataclass
class Arg:
    """An argument: its values (a strategy), whether a value is valid, the names a refusal may give."""

    strategy: Callable[[], st.SearchStrategy]
    valid: Callable[[Any], bool]
    names: tuple = ()


@dataclass
class Entry:
    """An entry point: ``call(arg, value)`` makes the call (raising :class:`Accepted` or returning on
    acceptance); ``args`` specifies each argument varied."""

    name: str
    call: Callable[[str, Any], Any]
    args: dict[str, Arg]
    cli: bool = False

    def cases(self) -> st.SearchStrategy:
        names = sorted(self.args)
        return st.sampled_from(names).flatmap(
            lambda a: self.args[a].strategy().map(lambda v, a=a: Case(self.name, a, v)))

    def names_for(self, arg: str) -> tuple:
        return (arg,) + tuple(self.args[arg].names)


def kwargs_call(fn, base: dict | Callable[[], dict]):
    """An :class:`Entry`'s ``call``: ``fn(**base)`` (``base`` a dict or a function making one) with ``arg``
    given ``value``."""
    def call(arg, value):
        kw = base() if callable(base) else dict(base)
        kw[arg] = value
        return fn(**kw)
    return call


@dataclass
class Outcome:
    """What came of ``case``: its class (one of :data:`CLASSES`) and a detail (the error message)."""

    case: Case
    cls: str
    detail: str = ""


@contextlib.contextmanager
def warnings_off():
    """Warnings off for the calls (an entry point's warning is not its outcome)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`Timeout` in the main thread after ``seconds`` (SIGALRM; no-op elsewhere)."""
    if seconds is None or not hasattr(signal, "setitimer"):
        yield
        return

    def alarm(signum, frame):
        raise Timeout()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _named(message: str, names) -> bool:
    return any(n and n in message for n in names)


def run_case(entry: Entry, case: Case, seconds: float | None = 20.0) -> Outcome:
    """Make the call of ``case`` and classify what came back."""
    try:
        valid = bool(entry.args[case.arg].valid(case.value))
    except Exception as e:  # noqa: BLE001 - a flaw of the catalogue's specification, reported as such
        return Outcome(case, "oracle-error", f"{type(e).__name__}: {e}")
    names = entry.names_for(case.arg)
    err = io.StringIO()
    try:
        with time_limit(seconds), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), \
                warnings_off():
            entry.call(case.arg, case.value)
    except Timeout:
        return Outcome(case, "hang", f"ran past {seconds} s")
    except Accepted:
        pass
    except SystemExit as e:
        code = e.code
        if code in (0, None):
            pass
        else:
            message = code if isinstance(code, str) else err.getvalue()
            if valid:
                return Outcome(case, "refused-valid", message.strip()[-300:])
            return Outcome(case, "refused-clearly" if _named(message, names) else "unnamed", message.strip()[-300:])
    except (ValueError, WarpDemError) as e:
        if valid:
            return Outcome(case, "refused-valid", f"{type(e).__name__}: {e}")
        return Outcome(case, "refused-clearly" if _named(str(e), names) else "unnamed", f"{type(e).__name__}: {e}")
    except Exception as e:  # noqa: BLE001 - classifying is the point
        return Outcome(case, "wrong-type", f"{type(e).__name__}: {e}")
    return Outcome(case, "accepted-valid" if valid else "silent")


def explore(entry: Entry, examples: int, seed: int = 0, seconds: float | None = 20.0, report=None) -> list[Outcome]:
    """``examples`` Hypothesis-drawn cases of ``entry``, each run and classified (nothing is asserted)."""
    outcomes: list[Outcome] = []

    @hypothesis_seed(seed)
    @settings(max_examples=examples, database=None, deadline=None, phases=[Phase.explicit, Phase.generate],
              suppress_health_check=list(HealthCheck), derandomize=False)
    @given(entry.cases())
    def run(case):
        out = run_case(entry, case, seconds)
        outcomes.append(out)
        if report is not None:
            report(out)

    run()
    return outcomes


def explore_isolated(entry: Entry, examples: int, seed: int, seconds: float) -> list[tuple[str, str, str]]:
    """:func:`explore` in a forked child; a child that dies is one ``crash`` (one ``hang`` if it stops answering)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read)
        out = os.fdopen(write, "w")
        code = 0
        try:
            explore(entry, examples, seed, seconds, report=lambda o: (out.write(json.dumps(
                [o.cls, repr(o.case), o.detail[:300]]) + "\n"), out.flush()))
        except BaseException as e:  # noqa: BLE001
            out.write(json.dumps(["crash", entry.name, f"harness: {type(e).__name__}: {e}"]) + "\n")
            code = 1
        out.flush()
        os._exit(code)
    os.close(write)
    records, buf = [], b""
    deadline = time.monotonic() + max(60.0, examples * (seconds or 20.0))
    while True:
        ready, _, _ = select.select([read], [], [], 1.0)
        if ready:
            chunk = os.read(read, 65536)
            if not chunk:
                break
            buf += chunk
        elif time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            records.append(["hang", entry.name, "the child stopped answering"])
            break
    os.close(read)
    _, status = os.waitpid(pid, 0)
    records += [json.loads(line) for line in buf.decode().splitlines() if line.strip()]
    if os.WIFSIGNALED(status):
        records.append(["crash", entry.name, f"killed by signal {os.WTERMSIG(status)}"])
    return [tuple(r) for r in records]
