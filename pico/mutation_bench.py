"""``pico bench mutation``: mutmut on one module at a time, with only the tests that mirror it.

For each module a temp folder gets a copy of the four packages, ``tests/`` and
``pyproject.toml`` with a ``[tool.mutmut]`` table that mutates that one file and selects its
tests; ``mutmut run`` works there (its ``mutants/`` copy too), so the source tree is never
touched. Its verdicts (``mutants/<module>.meta``) give one row of the table, and mutmut's own
``get_diff_for_mutant`` the surviving mutants' diffs. Too slow for CI: run it on a module when
that module changes (``pico bench mutation --modules common/geometry.py``).

The tests that mirror a module: ``common/geometry.py`` -> ``tests/common/test_geometry.py``
(the same for ``worlds/`` and ``pico/``); ``services/planner/costmap.py`` -> every test file in
``tests/planner/`` but the shells' (``SHELL_TESTS``: real Zenoh, a browser or ``pico run``
processes, whose mutated code would not be this process's anyway).
"""

from __future__ import annotations

import codecs
import datetime
import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

from pico.progress import clock_text

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("common", "worlds", "services", "pico")
DATA = ("deploy",)  # read by the code under test (the profiles), copied beside the packages
TOOL = "mutmut"
# the tests of the shells: over real Zenoh, in a browser, or `pico run` as processes
SHELL_TESTS = ("test_service.py", "test_browser.py", "test_replay.py")
PURE_COMMON = ("features", "geometry", "raycast", "world", "messages")
NOT_ALGORITHMS = ("__init__.py", "__main__.py", "service.py")

# mutmut 3's exit codes per mutant (mutmut.stats.status_by_exit_code); any other: "suspicious"
STATUS_BY_CODE: dict[int | None, str] = {
    0: "survived",
    1: "killed",
    3: "killed",  # an internal error in pytest is a kill
    2: "interrupted",
    5: "no tests",
    33: "no tests",
    34: "skipped",
    35: "suspicious",
    36: "timeout",
    37: "caught by type check",
    24: "timeout",  # SIGXCPU: past the CPU-time limit
    -24: "timeout",
    152: "timeout",
    255: "timeout",
    -11: "segfault",
    -9: "segfault",
    None: "not checked",
}
COUNTED = ("killed", "survived", "no tests", "timeout")  # the table's columns; the rest: other

# run in the work folder by the venv's Python: mutmut's own diff of each mutant, as JSON
DIFF_SCRIPT = """
import json, sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
path, names = sys.argv[1], sys.argv[2:]
print(json.dumps({name: get_diff_for_mutant(name, path=path) for name in names}))
"""


class MutationError(Exception):
    """A module, a test path or the tool that is not there: said before anything runs."""


# ---------------------------------------------------------------------------------------------
# which modules, which tests


def default_modules(root: Path = ROOT) -> list[str]:
    """The pure algorithm modules: common's five, each service's but its shell, the judge's."""
    services = sorted(
        path.relative_to(root).as_posix()
        for path in (root / "services").glob("*/*.py")
        if path.name not in NOT_ALGORITHMS
    )
    return [f"common/{name}.py" for name in PURE_COMMON] + services + ["pico/evaluation.py"]


def module_path(text: str, root: Path = ROOT, cwd: Path | None = None) -> str:
    """``text`` (from the working folder or the project's root) as ``package/.../name.py``."""
    given = Path(text)
    candidates = [given] if given.is_absolute() else [(cwd or Path.cwd()) / given, root / given]
    for candidate in candidates:
        if candidate.is_file():
            relative = _inside(candidate.resolve(), root.resolve())
            if relative is None or relative.parts[0] not in PACKAGES or relative.suffix != ".py":
                raise MutationError(f"{text}: not a module of {', '.join(PACKAGES)}")
            return relative.as_posix()
    raise MutationError(f"{text}: no such module")


def selected_path(text: str, root: Path = ROOT, cwd: Path | None = None) -> str:
    """A ``--tests`` argument (a file, a folder or a node id ``FILE::NAME``) from the root."""
    path, sep, node = text.partition("::")
    given = Path(path)
    candidates = [given] if given.is_absolute() else [(cwd or Path.cwd()) / given, root / given]
    for candidate in candidates:
        if candidate.exists():
            relative = _inside(candidate.resolve(), root.resolve())
            if relative is None or relative.parts[0] != "tests":
                raise MutationError(f"{text}: not under tests/")
            return relative.as_posix() + sep + node
    raise MutationError(f"{text}: no such test file or folder")


def _inside(path: Path, root: Path) -> Path | None:
    try:
        return path.relative_to(root)
    except ValueError:
        return None


def mirror_tests(module: str, root: Path = ROOT) -> list[str]:
    """The tests that mirror ``module`` (relative to ``root``); MutationError if there are none."""
    parts = Path(module).parts
    if parts[0] == "services" and len(parts) == 3:
        folder = root / "tests" / parts[1]
        found = sorted(
            path.relative_to(root).as_posix()
            for path in folder.glob("test_*.py")
            if path.name not in SHELL_TESTS
        )
    else:
        mirror = Path("tests", *parts[:-1], f"test_{parts[-1]}")
        found = [mirror.as_posix()] if (root / mirror).is_file() else []
    if not found:
        raise MutationError(f"{module}: no tests mirror it; name them with --tests")
    return found


def mutmut_table(module: str, tests: Sequence[str]) -> str:
    """The ``[tool.mutmut]`` table: copy every package, mutate ``module``, run ``tests``."""
    settings = {
        "source_paths": list(PACKAGES),
        "also_copy": list(DATA),
        "only_mutate": [module],
        "pytest_add_cli_args_test_selection": list(tests),
        "pytest_add_cli_args": ["-p", "no:cacheprovider"],
    }
    lines = [f"{key} = {json.dumps(value)}" for key, value in settings.items()]
    return "\n\n[tool.mutmut]\n" + "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# mutmut's verdicts -> the table


def status_of(code: int | None) -> str:
    return STATUS_BY_CODE.get(code, "suspicious")


@dataclass
class Survivor:
    """A mutant no test killed: mutmut's name, the function, the line it changes, the diff."""

    name: str
    function: str
    line: int | None
    diff: list[str] = field(default_factory=list)


@dataclass
class ModuleResult:
    module: str
    tests: list[str]
    counts: dict[str, int]  # status -> mutants
    seconds: float = 0.0
    survivors: list[Survivor] = field(default_factory=list)
    untested: dict[str, int] = field(default_factory=dict)  # function no test calls -> mutants
    timed_out: list[str] = field(default_factory=list)  # mutmut's names of the timeouts
    error: str | None = None

    @property
    def mutants(self) -> int:
        return sum(self.counts.values())

    @property
    def other(self) -> int:
        return sum(n for status, n in self.counts.items() if status not in COUNTED)

    @property
    def score(self) -> float | None:
        return mutation_score(self.counts)


def count_statuses(exit_codes: Mapping[str, int | None]) -> dict[str, int]:
    """Mutants per status, every column of the table there (0 when none)."""
    counts = Counter(status_of(code) for code in exit_codes.values())
    return {status: counts.get(status, 0) for status in COUNTED} | {
        status: n for status, n in sorted(counts.items()) if status not in COUNTED
    }


def mutation_score(counts: Mapping[str, int]) -> float | None:
    """Per cent of the mutants the tests catch (killed or timed out) among those judged: the
    survivors count against, with the mutants of functions no test calls; the rest (skipped,
    suspicious, not checked) are out. None when nothing was judged."""
    caught = counts.get("killed", 0) + counts.get("timeout", 0)
    judged = caught + counts.get("survived", 0) + counts.get("no tests", 0)
    return 100.0 * caught / judged if judged else None


def function_of(name: str, module: str) -> str:
    """``pico.evaluation.xǁStandStillǁupdate__mutmut_3`` -> ``StandStill.update``."""
    dotted = module.removesuffix(".py").replace("/", ".")
    local = name.removeprefix(dotted + ".").split("__mutmut_")[0]
    if local.startswith("xǁ"):
        return ".".join(part for part in local.split("ǁ")[1:] if part)
    return local.removeprefix("x_")


def short_diff(diff: str, width: int = 96) -> list[str]:
    """The changed lines of a unified diff, each ``- old``/``+ new`` without its indentation."""
    lines = []
    for line in diff.splitlines():
        if line[:1] in "+-" and not line.startswith(("+++", "---")):
            text = f"{line[0]} {line[1:].strip()}"
            lines.append(text if len(text) <= width else text[: width - 3] + "...")
    return lines


def read_result(meta: Mapping[str, Any], module: str, tests: list[str]) -> ModuleResult:
    """A module's row and its survivors (no diffs yet) from mutmut's ``.meta`` JSON."""
    codes: dict[str, int | None] = meta["exit_code_by_key"]
    spans: dict[str, list[int]] = meta.get("source_span_by_key", {})
    result = ModuleResult(module, tests, count_statuses(codes))
    untested: Counter[str] = Counter()
    for name, code in sorted(codes.items(), key=lambda item: _order(item[0], spans)):
        if status_of(code) == "survived":
            span = spans.get(name)
            line = span[0] if span else None
            result.survivors.append(Survivor(name, function_of(name, module), line))
        elif status_of(code) == "no tests":
            untested[function_of(name, module)] += 1
        elif status_of(code) == "timeout":
            result.timed_out.append(name)
    result.untested = dict(sorted(untested.items()))
    return result


def _order(name: str, spans: Mapping[str, list[int]]) -> tuple[int, int, str, int]:
    """By line, column, then mutmut's number (``__mutmut_9`` before ``__mutmut_11``)."""
    span = spans.get(name) or [0, 0]
    head, _, number = name.rpartition("__mutmut_")
    return span[0], span[1], head, int(number) if number.isdigit() else 0


# ---------------------------------------------------------------------------------------------
# printing


COLUMNS = ("module", "mutants", "killed", "survived", "no tests", "timeout", "score %", "time")


def table_row(result: ModuleResult) -> str:
    if result.error is not None:
        cells = [f"`{result.module}`", "failed: " + result.error] + [""] * 5
    else:
        score = result.score
        cells = [f"`{result.module}`", str(result.mutants)]
        cells += [str(result.counts[status]) for status in COUNTED]
        cells.append("-" if score is None else f"{score:.1f}")
    return "| " + " | ".join([*cells, clock_text(result.seconds)]) + " |"


def format_table(results: Sequence[ModuleResult]) -> str:
    """The markdown table: one row a module, ``score %`` as in ``mutation_score``."""
    header = "| " + " | ".join(COLUMNS) + " |"
    rule = "|" + "|".join(["---"] + ["---:"] * (len(COLUMNS) - 1)) + "|"
    return "\n".join([header, rule, *(table_row(r) for r in results)])


def format_survivors(result: ModuleResult) -> list[str]:
    """A module's surviving mutants (``file:line function`` and the changed lines), then the
    functions that no selected test calls."""
    lines = [f"surviving mutants of {result.module}: {len(result.survivors)}"]
    for survivor in result.survivors:
        where = f"{result.module}:{survivor.line}" if survivor.line else result.module
        lines.append(f"  {where} {survivor.function} ({survivor.name.rsplit('.', 1)[-1]})")
        lines += [f"      {text}" for text in survivor.diff]
    if result.untested:
        calls = ", ".join(f"{name} ({n})" for name, n in result.untested.items())
        lines.append(f"  no selected test calls (mutants): {calls}")
    if result.timed_out:
        lines.append(
            f"  timed out (caught): {', '.join(n.rsplit('.', 1)[-1] for n in result.timed_out)}"
        )
    if result.other:
        others = {s: n for s, n in result.counts.items() if s not in COUNTED and n}
        lines.append(f"  other verdicts: {others}")
    return lines


# ---------------------------------------------------------------------------------------------
# mutmut's output -> progress lines


class ProgressNotes:
    """Turns mutmut's spinner output into a few lines: each phase once, then the count of
    mutants checked at every ``step`` per cent or ``every_s`` seconds, whichever comes first."""

    PHASES = re.compile(r"(Generating mutants|Running stats|Running clean tests|"
                        r"Running forced fail test|Running mutation testing|done in .*|"
                        r"Failed to .*|Stopping early.*)")  # fmt: skip
    COUNT = re.compile(r"(\d+)/(\d+)\s+🎉 (\d+) 🫥 (\d+)\s+⏰ (\d+)\s+🤔 (\d+)\s+🙁 (\d+)")

    def __init__(
        self, step: int = 10, every_s: float = 60.0, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.step, self.every_s, self.clock = step, every_s, clock
        self.started = self.last_s = clock()
        self.phase = ""
        self.said_share = -1

    def feed(self, text: str) -> str | None:
        """The line to print for this piece of mutmut's output, or None."""
        found = self.COUNT.search(text)
        if found:
            return self._count(*(int(g) for g in found.groups()))
        phase = self.PHASES.search(text)
        if phase and phase.group(1) != self.phase:
            self.phase = phase.group(1)
            return f"    {self.phase}"
        return None

    def _count(self, done: int, total: int, *verdicts: int) -> str | None:
        killed, untested, timeout, _suspicious, survived = verdicts
        share = 100 * done // total // self.step * self.step if total else 100
        now = self.clock()
        if share <= self.said_share and now - self.last_s < self.every_s:
            return None
        self.said_share, self.last_s = max(share, self.said_share), now
        return (
            f"    {done}/{total} mutants checked ({clock_text(now - self.started)}):"
            f" {killed} killed, {survived} survived, {untested} no tests, {timeout} timeout"
        )


def pieces(stream: IO[bytes]) -> Iterator[str]:
    """The non-blank pieces of a stream of output, split at each carriage return or newline."""
    decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
    pending = ""
    while chunk := os.read(stream.fileno(), 4096):
        *done, pending = re.split(r"[\r\n]", pending + decoder.decode(chunk))
        yield from (piece for piece in done if piece.strip())
    if pending.strip():
        yield pending


# ---------------------------------------------------------------------------------------------
# running it


def tool_version() -> str:
    """mutmut's version; MutationError when it is not installed."""
    if importlib.util.find_spec(TOOL) is None:
        raise MutationError(
            f"{TOOL} is not installed: pip install -e '.[dev]' (or pip install {TOOL}==3.10.0)"
        )
    return importlib.metadata.version(TOOL)


def prepare(workdir: Path, module: str, tests: Sequence[str], root: Path = ROOT) -> None:
    """The copy mutmut works in: the packages, the tests, what they read (``deploy/``), and
    pyproject.toml with its table."""
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in (*PACKAGES, "tests", *DATA):
        shutil.copytree(root / name, workdir / name, ignore=skip)
    text = (root / "pyproject.toml").read_text()
    if "[tool.mutmut]" in text:
        raise MutationError("pyproject.toml has its own [tool.mutmut]; this bench writes one")
    (workdir / "pyproject.toml").write_text(text + mutmut_table(module, tests))


def run_tool(workdir: Path, jobs: int, say: Callable[[str], None]) -> int:
    """``mutmut run`` in ``workdir``, its output in ``mutmut.log`` there, a few lines said."""
    command = [sys.executable, "-m", TOOL, "run", "--max-children", str(jobs)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the copy, nothing else
    env["PYTHONUNBUFFERED"] = "1"  # each line as it comes, not 8 KiB at a time through the pipe
    notes = ProgressNotes()
    with (
        (workdir / "mutmut.log").open("w", buffering=1) as log,
        subprocess.Popen(
            command, cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        ) as proc,
    ):
        assert proc.stdout is not None
        for piece in pieces(proc.stdout):
            log.write(piece + "\n")
            note = notes.feed(piece)
            if note:
                say(note)
    return proc.returncode


def add_diffs(result: ModuleResult, workdir: Path) -> str | None:
    """Each survivor's changed lines, from mutmut's own diff (run in ``workdir``); what went
    wrong, if anything did."""
    if not result.survivors:
        return None
    names = [s.name for s in result.survivors]
    done = subprocess.run(
        [sys.executable, "-c", DIFF_SCRIPT, result.module, *names],
        cwd=workdir, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        return (done.stderr.strip().splitlines() or ["?"])[-1]
    diffs: dict[str, str] = json.loads(done.stdout)
    for survivor in result.survivors:
        survivor.diff = short_diff(diffs.get(survivor.name, ""))
    return None


def log_tail(workdir: Path, lines: int = 12) -> list[str]:
    path = workdir / "mutmut.log"
    return path.read_text(errors="replace").splitlines()[-lines:] if path.exists() else []


def mutate_module(
    module: str, tests: list[str], jobs: int, keep: bool, say: Callable[[str], None]
) -> ModuleResult:
    """One module: prepare the copy, run mutmut, read its verdicts and the survivors' diffs."""
    started = time.monotonic()
    workdir = Path(tempfile.mkdtemp(prefix="pico-mutation-"))
    prepare(workdir, module, tests)
    say(f"    work folder {workdir}, tests: {' '.join(tests)}")
    code = run_tool(workdir, jobs, say)
    meta = workdir / "mutants" / f"{module}.meta"
    if code != 0 or not meta.exists():
        result = ModuleResult(module, tests, {}, error=f"mutmut exit {code}")
        say(f"    mutmut failed (exit {code}); the end of {workdir / 'mutmut.log'}:")
        for line in log_tail(workdir):
            say(f"      {line}")
        keep = True
    else:
        result = read_result(json.loads(meta.read_text()), module, tests)
        failed = add_diffs(result, workdir)
        if failed:
            say(f"    no diffs of the survivors: {failed}")
    result.seconds = time.monotonic() - started
    if keep:
        say(f"    kept {workdir} (cd there: mutmut browse, mutmut show NAME)")
    else:
        shutil.rmtree(workdir, ignore_errors=True)
    return result


def _commit(root: Path = ROOT) -> str | None:
    try:
        done = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        )
    except OSError:
        return None
    return done.stdout.strip() or None


def plan(
    modules: Sequence[str] | None, tests: Sequence[str] | None, root: Path = ROOT
) -> list[tuple[str, list[str]]]:
    """Each module with its tests, every path checked before anything runs."""
    chosen = [module_path(m, root) for m in modules] if modules else default_modules(root)
    given = [selected_path(t, root) for t in tests] if tests else None
    return [(m, given or mirror_tests(m, root)) for m in chosen]


def report_json(results: Sequence[ModuleResult], version: str) -> dict[str, Any]:
    return {
        "tool": f"{TOOL} {version}",
        "commit": _commit(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "modules": [
            asdict(r) | {"mutants": r.mutants, "score": r.score, "other": r.other} for r in results
        ],
    }


def run_mutation_bench(
    modules: Sequence[str] | None,
    tests: Sequence[str] | None,
    report: Path,
    jobs: int = 1,
    keep: bool = False,
) -> int:
    """The bench: 2 on a bad path or no mutmut, 1 when mutmut failed on a module, else 0."""
    try:
        version = tool_version()
        work = plan(modules, tests)
    except MutationError as exc:
        print(f"pico: {exc}", file=sys.stderr)
        return 2
    print(f"pico bench mutation: {TOOL} {version} on {len(work)} module(s), {jobs} at a time")
    results = []
    for k, (module, module_tests) in enumerate(work, 1):
        print(f"[{k}/{len(work)}] {module}", flush=True)
        result = mutate_module(module, module_tests, jobs, keep, lambda t: print(t, flush=True))
        print(f"    done in {clock_text(result.seconds)}", flush=True)
        results.append(result)
    print()
    print(format_table(results))
    for result in results:
        if result.error is None or result.survivors:
            print()
            print("\n".join(format_survivors(result)))
    report.write_text(json.dumps(report_json(results, version), indent=1, ensure_ascii=False))
    print(f"\nreport: {report}")
    return 1 if any(r.error for r in results) else 0
