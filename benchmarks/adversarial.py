"""Adversarial campaign: many fuzzed command lines, each in a watched worker; counts of how they ended.

The cases are those of the test suite (``tests/test_adversarial.py``),
drawn from each command's own parser by
:func:`morphopack.workflows.runtime.adversarial.command_lines`, only many
more. Each case runs in a worker process, in a fresh folder of inputs, under
a watchdog: a case that runs past ``--limit`` seconds is a *hang* (the worker
is killed and replaced), a worker that dies (a signal: segmentation fault,
abort, the OOM killer) is a *crash*. The rest is classified by
:func:`~morphopack.workflows.runtime.adversarial.classify`: *clean* (status
0 or 2, one line, nothing left over), *internal* (status 1), *messy* (more
lines, a traceback), *partial* (temporaries, locks or snapshots left, or a
failed run that changed or added files).

The table gives, per command, the cases and each outcome as a count, the
clean fraction and how many clean cases ran to the end (exit 0); examples of every outcome that is not clean follow (the
command line and the last stderr line). Written to
``benchmarks/results/adversarial.md`` (``adversarial_quick.md`` with
``--quick``).

``compact`` and ``study`` cases stop where the engine or study would start,
so that a campaign of thousands fits in minutes; ``--launch`` draws only
those commands and runs them whole, LIGGGHTS, YADE and the studies' Monte
Carlo included (``adversarial_launch.md``; give a ``--limit`` of minutes).

    python benchmarks/adversarial.py [--quick] [--cases N] [--limit SECONDS] [--seed S] [--launch]
"""

from __future__ import annotations

import argparse
import multiprocessing
import shlex
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed

from morphopack.workflows.runtime.adversarial import BASE, LAUNCHING, command_lines, make_inputs, run_case

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import RESULTS, Machine, markdown_table, write_text  # noqa: E402

KINDS = ("clean", "internal", "messy", "partial", "hang", "crash")


def _worker(connection, launch):
    """Run the cases sent on ``connection`` (in-process, each in a fresh folder); send back their outcomes."""
    while True:
        argv = connection.recv()
        with tempfile.TemporaryDirectory(prefix="adversarial-") as folder:
            make_inputs(folder)
            outcome = run_case(argv, folder, launch=launch)
        connection.send((outcome.kind, outcome.status, outcome.stderr[-1:] if outcome.stderr else [],
                         outcome.detail))


class Watched:
    """A worker process with a watchdog: :meth:`run` returns the outcome, ``hang`` or ``crash``."""

    def __init__(self, limit, launch=False):
        self.limit, self.launch = limit, launch
        self.context = multiprocessing.get_context("fork")
        self.process = None

    def _start(self):
        self.parent, child = self.context.Pipe()
        # not a daemon when the studies run whole: they start worker processes of their own
        self.process = self.context.Process(target=_worker, args=(child, self.launch), daemon=not self.launch)
        self.process.start()

    def run(self, argv):
        if self.process is None or not self.process.is_alive():
            self._start()
        self.parent.send(argv)
        if self.parent.poll(self.limit):
            try:
                return self.parent.recv()
            except EOFError:
                pass
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
            self.process = None
            return "hang", None, [], f"over {self.limit} s"
        self.process.join()
        code = self.process.exitcode
        self.process = None
        return "crash", code, [], f"worker died with exit code {code}"

    def close(self):
        if self.process is not None and self.process.is_alive():
            self.process.kill()
            self.process.join()


def campaign(cases, limit, seed, launch=False):
    """{command: Counter of kinds}, {kind: [(argv, detail)]} over ``cases`` fuzzed command lines.

    ``launch``: only the commands that start an engine or a study, run whole.
    """
    counts, examples = defaultdict(Counter), defaultdict(list)
    worker = Watched(limit, launch)
    commands = [name for name in BASE if name.split()[0] in LAUNCHING] if launch else None

    def one(argv):
        kind, status, last, detail = worker.run(argv)
        command = next(name for name in sorted(BASE, key=len, reverse=True) if argv[:len(name.split())] == name.split())
        counts[command][kind] += 1
        counts[command]["exit 0"] += kind == "clean" and status == 0
        if kind != "clean" and len(examples[kind]) < 12:
            examples[kind].append((argv, detail if last and last[0] in detail else f"{detail} {' '.join(last)}".strip()))

    test = settings(max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
                    derandomize=seed is None, suppress_health_check=list(HealthCheck))(
        given(argv=command_lines(commands=commands))(one))
    if seed is not None:
        test = hypothesis_seed(seed)(test)
    try:
        test()
    finally:
        worker.close()
    return counts, examples


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="100 cases (the default is 1000)")
    parser.add_argument("--cases", type=int, default=None, help="number of fuzzed command lines")
    parser.add_argument("--limit", type=float, default=60.0, help="seconds after which a case is a hang")
    parser.add_argument("--seed", type=int, default=None, help="seed of the case generator (default: derandomized)")
    parser.add_argument("--launch", action="store_true",
                        help="only compact and study, run whole (LIGGGHTS, YADE, the studies' Monte Carlo); "
                        "writes adversarial_launch.md")
    args = parser.parse_args(argv)
    cases = args.cases or (100 if args.quick else 1000)
    machine = Machine(" ".join(["python benchmarks/adversarial.py", *(argv if argv is not None else sys.argv[1:])]))
    began = time.perf_counter()
    counts, examples = campaign(cases, args.limit, args.seed, args.launch)
    total = sum(counts.values(), Counter())
    rows = []
    for command in sorted(counts) + ["all"]:
        c = total if command == "all" else counts[command]
        n = sum(c[k] for k in KINDS)
        rows.append([f"**{command}**" if command == "all" else command, n, *(c[k] for k in KINDS),
                     f"{c['clean'] / n:.3f}" if n else "-", c["exit 0"]])
    lines = ["# Adversarial campaign: fuzzed command lines", "",
             f"{sum(total[k] for k in KINDS)} cases in {time.perf_counter() - began:.0f} s, at most {args.limit:g} s each; "
             "every command's options drawn from its own parser (extreme numbers, odd paths, free text). "
             "clean: status 0 or 2 with one line and nothing left over; exit 0: the clean cases that ran to the end "
             "(the others were refused in one line); " + (
                 "compact and study only, run whole: the DEM engine or the study ran for real."
                 if args.launch else "compact and study run their own checks up to the launch of the engine or "
                 "study (exit 0: it would start; `--launch` runs them)."), "",
             markdown_table(["command", "cases", *KINDS, "clean fraction", "exit 0"], rows,
                            align="l" + "r" * (len(KINDS) + 3)),
             ""]
    for kind in KINDS[1:]:
        if examples[kind]:
            lines += [f"## {kind}", ""]
            lines += [f"- `{shlex.join(a)}`: {d}" for a, d in examples[kind]]
            lines.append("")
    lines += [machine.line(), ""]
    text = "\n".join(lines)
    print(text)
    stem = "adversarial_launch" if args.launch else "adversarial"
    write_text(RESULTS / (f"{stem}_quick.md" if args.quick else f"{stem}.md"), text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
