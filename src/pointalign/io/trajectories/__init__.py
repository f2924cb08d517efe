"""Trajectory files: TUM, KITTI and EuRoC/ASL CSV, sniffed, read and written (``formats``), and which file
extensions can never be one (``extensions``).
"""
