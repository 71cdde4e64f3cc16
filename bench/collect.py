"""Assemble docs/benchmarks.md from the fragments each benchmark writes in docs/bench/.

    .venv/bin/python bench/collect.py
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ORDER = ["sim.md", "perception.md", "learning.md", "paper_preset_time.md", "loop_latency.md", "loop_latency_profile.md",
         "transport_profiles.md"]


def main() -> int:
    parts = ["# Benchmarks", "",
             "Each section below was written by the benchmark command it names (`make bench` runs them all), on "
             "the machine it names. The machine is shared and noisy: compare figures within one section, not "
             "across sections.", ""]
    fragments = ROOT / "docs" / "bench"
    names = [n for n in ORDER if (fragments / n).exists()]
    names += sorted(p.name for p in fragments.glob("*.md") if p.name not in ORDER)
    for name in names:
        text = (fragments / name).read_text().replace("](", "](bench/")  # relative links from docs/
        parts += ["#" + text.lstrip() if text.startswith("# ") else text, ""]
    (ROOT / "docs" / "benchmarks.md").write_text("\n".join(parts))
    print(f"wrote docs/benchmarks.md from {len(names)} fragments")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
