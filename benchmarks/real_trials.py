"""The public Heidelberg thumb trials (tests/data/heidelberg/, CC BY 4.0) fitted with the command
line, one trial at a time and as pairs, over the admissible set and as the literal published
problem: a Markdown table.

Run: ``python benchmarks/real_trials.py`` (about a minute: twelve ``cmcfit fit`` processes);
``--docs`` also writes the table into docs/admissible.md (between its ``real-trials`` markers).
Each case runs ``cmcfit fit TRIAL [TRIAL] --map preset:qualisys-heidelberg --method anatomy -o
MODEL`` (the published anatomy cost, whose literal problem the table is about; defaults: the
admissible set) and the same with ``--admissible off``, and reads the model files. Columns:
trial(s); the verdict and its reason codes (the model file's ``quality``, as the command printed
it); FE/AA/PS range of motion (degrees, shortest arcs), skew (degrees) and d (mm) of the final
model; the rejected literal minimum of each repetition (its cost against the admissible one, and
its FE range as the published cost measures it); the literal published problem's answer (FE
range, cost).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "heidelberg"
DOC = ROOT / "docs" / "admissible.md"
BEGIN, END = "<!-- real-trials: begin -->", "<!-- real-trials: end -->"
TRIALS = ("Thumb_abduction_trial0", "Thumb_abduction_trial1", "Thumb_flexion_trial0",
          "Thumb_flexion_trial1")
SHORT = {"Thumb_abduction_trial0": "abduction 0", "Thumb_abduction_trial1": "abduction 1",
         "Thumb_flexion_trial0": "flexion 0", "Thumb_flexion_trial1": "flexion 1"}


def _fit(names: tuple[str, ...], out: Path, *extra: str) -> tuple[dict, str]:
    cmd = [sys.executable, "-m", "cmcfit", "fit", *(str(DATA / f"{n}.csv") for n in names),
           "--map", "preset:qualisys-heidelberg", "--method", "anatomy", "-o", str(out), *extra]
    run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.read_text(encoding="utf-8")), run.stdout


def table() -> list[str]:
    cases = [(n,) for n in TRIALS] + [TRIALS[:2], TRIALS[2:]]
    lines = [("| trial | verdict | reasons | FE/AA/PS RoM ° | skew ° | d mm | rejected literal "
             "minimum | literal problem: FE RoM °, cost |"),
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    with tempfile.TemporaryDirectory() as tmp:
        for k, names in enumerate(cases):
            res, printed = _fit(names, Path(tmp) / f"{k}.json")
            off, _ = _fit(names, Path(tmp) / f"{k}_off.json", "--admissible", "off")
            q = res["quality"]
            assert f"verdict: {q['verdict'].upper() if q['verdict'] != 'ok' else 'ok'}" \
                in printed, "the command did not print the verdict"
            lits = []
            for i, rep in enumerate(res["repetitions"]):
                lit = rep.get("literal_minimum")
                tag = f"rep {i + 1}: " if len(names) == 2 else ""
                lits.append(f"{tag}none found" if lit is None else
                            f"{tag}{lit['cost']:.3f} vs {rep['search_cost']:.3f}, FE "
                            f"{lit['rom_deg']['fe']:.0f}°")
            rom = res["rom_deg"]
            codes = ", ".join(dict.fromkeys(r["code"] for r in q["reasons"])) or "-"
            lines.append(f"| {' + '.join(SHORT[n] for n in names)} | {q['verdict']} | {codes} | "
                         f"{rom['fe']:.1f} / {rom['aa']:.1f} / {rom['ps']:.1f} | "
                         f"{res['skew_deg']:.1f} | {res['d_mm']:.2f} | {'; '.join(lits)} | "
                         f"{off['rom_deg']['fe']:.1f}, {off['objective']['value']:.3f} |")
            print(lines[-1], flush=True)
    return lines


def main(argv: list[str]) -> None:
    lines = table()
    if "--docs" in argv:
        text = DOC.read_text(encoding="utf-8")
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        DOC.write_text(head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + tail,
                       encoding="utf-8")
        print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    main(sys.argv[1:])
