"""Real trials and deliberate mistakes through ``cmcfit fit``: the verdict, reasons and advice.

Run: ``python benchmarks/lab_mistakes.py [OUT.md] [--docs]`` (a few minutes: about a dozen
``cmcfit fit`` processes); ``--docs`` also writes the short table (verdict and reason codes) into
docs/verdict.md between its ``lab-mistakes`` markers. Cases: the four Heidelberg trials (tests/data/heidelberg/, ``preset:qualisys-heidelberg``)
one at a time and as pairs; a phantom right hand (``cmcfit simulate --subjects 1 --seed 0``) fitted
as it is, with ``--side left``, with H2/H3 swapped, with T2/T3 swapped; six foot markers of a gait
C3D (tests/data/c3d/Sample01/Eb015pi.c3d) mapped to H1-T3. Each row: the case, the exit code, the
verdict and reason lines exactly as printed (everything up to the first blank line of the output),
and the FE axis location ``A_h[:3, 3]`` (hand TCS, mm) of the written model.

``--before REV`` also fits every case with the code of the git revision ``REV`` (its ``src/``
exported to a temporary folder, its own kernel cache) and prints, per case, the verdict, the
reason codes (each once, from the model file) and ``quality.next_step`` before and after.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HD = ROOT / "tests" / "data" / "heidelberg"
C3D = ROOT / "tests" / "data" / "c3d" / "Sample01" / "Eb015pi.c3d"
HMAP = "preset:qualisys-heidelberg"
DOC = ROOT / "docs" / "verdict.md"
BEGIN, END = "<!-- lab-mistakes: begin -->", "<!-- lab-mistakes: end -->"
RIGHT = {"H1": "RMC3B", "H2": "RMC3H", "H3": "RMC2H", "T1": "RTMCB", "T2": "RTMCH",
         "T3": "RTMCU"}


def _inline(m: dict[str, str]) -> str:
    return ",".join(f"{k}={v}" for k, v in m.items())


def cases(ph: Path) -> list[tuple[str, list[str]]]:
    h = {n: str(HD / f"Thumb_{n}.csv") for n in ("abduction_trial0", "abduction_trial1",
                                                  "flexion_trial0", "flexion_trial1")}
    reps = [str(ph / "S01_right_rep1.trc"), str(ph / "S01_right_rep2.trc")]
    swap_h = dict(RIGHT, H2=RIGHT["H3"], H3=RIGHT["H2"])
    swap_t = dict(RIGHT, T2=RIGHT["T3"], T3=RIGHT["T2"])
    foot = "H1=RFT1,H2=RFT2,H3=RFT3,T1=LFT1,T2=LFT2,T3=LFT3"
    out = [(f"heidelberg {n.replace('_trial', ' ')}", [p, "--map", HMAP]) for n, p in h.items()]
    out += [("heidelberg abduction 0+1", [h["abduction_trial0"], h["abduction_trial1"], "--map", HMAP]),
            ("heidelberg flexion 0+1", [h["flexion_trial0"], h["flexion_trial1"], "--map", HMAP]),
            ("phantom right, as is", [*reps, "--side", "right", "--map", _inline(RIGHT)]),
            ("phantom right, --side left", [*reps, "--side", "left", "--map", _inline(RIGHT)]),
            ("phantom right, H2/H3 swapped", [*reps, "--side", "right", "--map", _inline(swap_h)]),
            ("phantom right, T2/T3 swapped", [*reps, "--side", "right", "--map", _inline(swap_t)]),
            ("gait C3D foot markers", [str(C3D), "--map", foot]),
            # the published estimator, one flag away from the default (``hybrid``)
            ("heidelberg abduction 0+1, --method anatomy",
             [h["abduction_trial0"], h["abduction_trial1"], "--map", HMAP, "--method", "anatomy"]),
            ("heidelberg flexion 0+1, --method anatomy --repetitions joint",
             [h["flexion_trial0"], h["flexion_trial1"], "--map", HMAP, "--method", "anatomy",
              "--repetitions", "joint"])]
    return out


def _model_facts(path: Path) -> tuple[str, str, str]:
    """Verdict, reason codes (each once, in the file's order) and next step of a model file."""
    if not path.exists():
        return "-", "-", "-"
    q = json.loads(path.read_text(encoding="utf-8")).get("quality") or {}
    codes_ = ", ".join(dict.fromkeys(r["code"] for r in q.get("reasons", []))) or "-"
    return q.get("verdict", "none"), codes_, q.get("next_step") or "-"


def before_after(rev: str, tmp: Path, ph: Path) -> list[str]:
    """The table of verdict, codes and next step per case, with the code of ``rev`` and of this
    checkout."""
    src = tmp / "before"
    src.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    envs = {"before": dict(os.environ, PYTHONPATH=str(src / "src"),
                           CMCFIT_CACHE_DIR=str(tmp / "cache-before")),
            "after": dict(os.environ, PYTHONPATH=str(ROOT / "src"))}
    rows = ["| case | verdict before | codes before | verdict after | codes after | next step |",
            "| --- | --- | --- | --- | --- | --- |"]
    for k, (name, args) in enumerate(cases(ph)):
        facts = {}
        for which, env in envs.items():
            model = tmp / f"{which}_{k}.json"
            subprocess.run([sys.executable, "-m", "cmcfit", "fit", *args, "-o", str(model)],
                           capture_output=True, text=True, check=False, env=env, cwd=tmp)
            facts[which] = _model_facts(model)
        (vb, cb, _), (va, ca, na) = facts["before"], facts["after"]
        rows.append(f"| {name} | {vb} | {cb} | {va} | {ca} | {na.replace('|', '/')} |")
        print(rows[-1], flush=True)
    return rows


def compact(text: str) -> list[str]:
    """The verdict, reason, advice and warning lines of a ``cmcfit fit`` output."""
    keep = ("verdict:", "UNRELIABLE ", "WARNING ", "advice:", "next step:", "warning:", "error:",
            "cmcfit:")
    return [ln.strip() for ln in text.splitlines()
            if ln.strip().startswith(keep) and not ln.startswith("WARNING cmcfit.")]


def codes(lines: list[str]) -> tuple[str, str]:
    """The verdict and the reason codes (in printed order) of :func:`compact` lines."""
    verdict = lines[0].removeprefix("verdict: ").split(" (")[0] if lines else "-"
    found = [m.group(2) for ln in lines
             if (m := re.match(r"(UNRELIABLE|WARNING) (\w+)( \(.*?\))?:", ln))]
    return verdict, ", ".join(dict.fromkeys(found)) or "-"


def main(argv: list[str]) -> None:
    rows = ["| case | exit | printed (verdict, reasons, advice) | FE axis location y, z mm |",
            "| --- | --- | --- | --- |"]
    short = ["| case | exit | verdict | reasons | FE axis location y, z (mm, hand TCS) |",
             "| --- | --- | --- | --- | --- |"]
    with tempfile.TemporaryDirectory() as tmp:
        ph = Path(tmp) / "phantom"
        subprocess.run([sys.executable, "-m", "cmcfit", "simulate", str(ph), "--subjects", "1",
                        "--seed", "0"], check=True, capture_output=True)
        for k, (name, args) in enumerate(cases(ph)):
            model = Path(tmp) / f"{k}.json"
            run = subprocess.run([sys.executable, "-m", "cmcfit", "fit", *args, "-o", str(model)],
                                 capture_output=True, text=True, check=False)
            text = (run.stdout + run.stderr).strip()
            head = "\n".join(compact(text))
            loc = "-"
            if model.exists():
                res = json.loads(model.read_text(encoding="utf-8"))
                ah = res["A_h"]
                loc = f"{ah[1][3]:+.1f}, {ah[2][3]:+.1f}"
            cell = head.replace("|", "\\|").replace("\n", "<br>")
            rows.append(f"| {name} | {run.returncode} | {cell} | {loc} |")
            verdict, found = codes(compact(text))
            short.append(f"| {name} | {run.returncode} | {verdict} | {found} | {loc} |")
            print(f"=== {name} (exit {run.returncode}, loc {loc})\n{text}\n", flush=True)
        if "--before" in argv:
            rev = argv[argv.index("--before") + 1]
            print("\n".join(before_after(rev, Path(tmp), ph)))
    table = "\n".join(rows) + "\n"
    rev_at = argv.index("--before") + 1 if "--before" in argv else -1
    paths = [a for i, a in enumerate(argv) if i > 0 and i != rev_at and not a.startswith("--")]
    if paths:
        Path(paths[0]).write_text(table, encoding="utf-8")
    print(table)
    print("\n".join(short))
    if "--docs" in argv:
        text = DOC.read_text(encoding="utf-8")
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        DOC.write_text(head + BEGIN + "\n" + "\n".join(short) + "\n" + END + tail,
                       encoding="utf-8")
        print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    main(sys.argv)
