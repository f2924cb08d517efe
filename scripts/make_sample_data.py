"""Regenerate sample_data/ (deterministic: the same bytes every run)."""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))

from pointalign.samples.data import write_sample_data
from pointalign.samples.scans import write_scan_set

if __name__ == "__main__":
    folder = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "sample_data")
    for path in write_sample_data(folder) + write_scan_set(folder):
        print(os.path.relpath(path))
