"""The optimiser's report archive: memory and time of a report kept as a message or as bytes.

The archive keeps every published GenerationReport (``report_archive_size``, default 200,000)
for ``~/get_reports``. Side by side in one run, for typical APR 20 reports (12 parameters and
their names, one objective, the settings JSON in the first report only):

1. the memory held by N reports kept as message objects and as their CDR bytes (tracemalloc);
2. the time to serialize a report (the optimiser does it once per report; the bytes go to
   ``~/generation``, to the archive and to a batch);
3. the time to serve a full reply of MAX_REPLY reports from each form.

Prints the figures and writes the ``report_archive`` section of docs/results.md.

    python bench/report_archive.py [--reports 20000] [--no-write]
"""

from __future__ import annotations

import argparse
import gc
import json
import time
import tracemalloc

from balancing_interfaces.msg import GenerationReport
from rclpy.serialization import deserialize_message, serialize_message

from balancing_dev.results_md import write_section
from balancing_ros.models import get_model
from balancing_ros.nodes.conversions import float_array
from balancing_ros.nodes.report_archive import MAX_REPLY

DEFAULT_SIZE = 200_000  # report_archive_size's default


def typical_reports(count: int) -> list[GenerationReport]:
    """Reports as an APR 20 case 1 TLBO run publishes them (distinct values in each)."""
    names = list(get_model("apr20").variable_names)
    settings = json.dumps({"model": "apr20", "case_id": 1, "algorithm": "tlbo", "seed": 1})
    reports = []
    for g in range(count):
        msg = GenerationReport(run_id="0123456789abcdef", model="apr20", case_id=1)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000 + g, g
        msg.algorithm, msg.seed, msg.generation, msg.evaluations = "tlbo", 1, g, 50 * (g + 1)
        msg.best_fitness, msg.mean_fitness, msg.best_violation = 100.0 / (1 + g), 150.0, 0.0
        msg.best_parameters = float_array([0.001 * (g + i) for i in range(len(names))])
        msg.parameter_names = list(names)  # a list per report, as the optimiser makes them
        msg.best_objectives, msg.objective_names = float_array([100.0 / (1 + g)]), ["fav"]
        msg.settings_hash = "f" * 64  # one string for the run, as in the optimiser
        msg.settings = settings if g == 0 else ""
        reports.append(msg)
    return reports


def held_bytes(build) -> tuple[int, object]:
    """Bytes that ``build()``'s result holds (traced allocations that outlive the call)."""
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    kept = build()
    gc.collect()
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    return after - before, kept


def seconds_per(call, repeats: int) -> float:
    began = time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.perf_counter() - began) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reports", type=int, default=20_000)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    n = args.reports

    as_objects, objects = held_bytes(lambda: typical_reports(n))
    as_data, kept = held_bytes(lambda: [(m.generation, serialize_message(m)) for m in objects])
    serialize = seconds_per(lambda: serialize_message(objects[n // 2]), 20_000)
    reply = kept[:MAX_REPLY]
    serve_objects = seconds_per(lambda: list(objects[:MAX_REPLY]), 20)
    serve_data = seconds_per(
        lambda: [deserialize_message(d, GenerationReport) for _, d in reply], 5
    )
    cdr = sum(len(d) for _, d in kept) / n

    rows = [
        (
            "memory per kept report",
            f"{as_objects / n:,.0f} B",
            f"{as_data / n:,.0f} B",
            f"{as_data / as_objects:.2f}",
        ),
        (
            f"memory at the default size ({DEFAULT_SIZE:,})",
            f"{as_objects / n * DEFAULT_SIZE / 1e6:,.0f} MB",
            f"{as_data / n * DEFAULT_SIZE / 1e6:,.0f} MB",
            f"{as_data / as_objects:.2f}",
        ),
        (
            f"serve a reply of {MAX_REPLY}",
            f"{serve_objects * 1e3:.2f} ms",
            f"{serve_data * 1e3:.1f} ms",
            f"+{(serve_data - serve_objects) / MAX_REPLY * 1e6:.0f} us/report",
        ),
    ]
    lines = [
        "## The optimiser's report archive (`bench/report_archive.py`)",
        "",
        f"{n:,} typical APR 20 reports (12 parameters; CDR {cdr:.0f} bytes each); memory by "
        f"tracemalloc. Serializing a report took {serialize * 1e6:.1f} us; the optimiser does it "
        "once per report, and the same bytes go to `~/generation`, to the archive and to a batch.",
        "",
        "| | kept as messages | kept as CDR bytes (now) | ratio |",
        "|---|---:|---:|---:|",
        *(f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows),
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        print(f"wrote {write_section('report_archive', text)}")


if __name__ == "__main__":
    main()
