"""Registers every command on the group; each lives in its own module."""

from . import align_command, apply_check_commands, batch_command, demo_command, info_command  # noqa: F401
from .register_command import register_command as _register_command  # noqa: F401
