"""Collect the tables of bench/RESULTS_*.md into bench/RESULTS.md (run after any benchmark)."""

from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = ["stages", "grouping", "emotions", "arkit", "quality", "face", "symmetry"]


def main():
    parts = [
        "# Benchmark results\n",
        "Tables written by the scripts in bench/; rerun a script, then "
        "`.venv/bin/python bench/collect.py`.\n",
    ]
    files = sorted(HERE.glob("RESULTS_*.md"), key=lambda p: (ORDER + [p.stem[8:]]).index(p.stem[8:]))
    for f in files:
        text = f.read_text().replace("\n# ", "\n## ")
        parts.append(("#" + text) if text.startswith("# ") else text)
    (HERE / "RESULTS.md").write_text("\n".join(parts))


if __name__ == "__main__":
    main()
