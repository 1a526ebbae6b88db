"""The Lightning CLI now lives in :mod:`eventtransact.commands.lightning`; these names stay importable here."""

from eventtransact.commands.lightning import (  # noqa: F401
    EXIT_SIGINT,
    EXIT_SIGTERM,
    EventTransActCLI,
    FitInterrupted,
    interruption_message,
    keep_csv_rows,
    resume_command,
    run_lightning_cli,
)

__all__ = ["EXIT_SIGINT", "EXIT_SIGTERM", "EventTransActCLI", "FitInterrupted", "interruption_message",
           "keep_csv_rows", "resume_command", "run_lightning_cli"]
