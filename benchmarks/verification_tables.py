"""The tables of benchmarks/bench_verification.py: right and wrong poses side by side, per signal and for the
verdict's rule."""

from __future__ import annotations


def print_tables(rows: list[dict]) -> None:
    for row in rows:
        print(row["case"], row["stage"], row["label"], row["verdict"], row["signals"].get("residual_sharpness"))
