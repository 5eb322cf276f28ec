"""What a node's start costs before it serves: the import of its module, in a fresh process.

Every test, launch and campaign starts nodes, so this cost multiplies. Side by side in one run:
the interpreter alone, the import of each node's module (the optimiser brings the optimisers,
scipy.optimize and pymoo; the model node and the recorder do not), and the optimisers' package
for scale. Median of N fresh processes each, wall time.

Prints the figures and writes the ``node_startup`` section of docs/results.md.

    python bench/node_startup.py [--repeat 7] [--no-write]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from balancing_dev.results_md import write_section

IMPORTS = {
    "interpreter alone": "pass",
    "model node": "import balancing_ros.nodes.model_node",
    "recorder": "import balancing_ros.nodes.recorder_node",
    "optimiser node": "import balancing_ros.nodes.optimizer_node",
    "the optimisers (balancing_ros.optimizers)": "import balancing_ros.optimizers",
}


def median_seconds(code: str, repeat: int) -> float:
    """Median wall time of ``python -c code`` in fresh processes, s."""
    times = []
    for _ in range(repeat):
        began = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--no-write", action="store_true")
    options = parser.parse_args()
    figures = {label: median_seconds(code, options.repeat) for label, code in IMPORTS.items()}
    base = figures["interpreter alone"]
    rows = [
        f"| {label} | {seconds:.3f} | {seconds / base:.1f}x |" for label, seconds in figures.items()
    ]
    text = "\n".join(
        [
            "## Node start-up (`bench/node_startup.py`)",
            "",
            f"Import of each node's module in a fresh process, median of {options.repeat}, "
            "against the interpreter alone:",
            "",
            "| what | s | vs interpreter |",
            "|---|---|---|",
            *rows,
        ]
    )
    print(text)
    if not options.no_write:
        write_section("node_startup", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
