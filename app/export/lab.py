"""Lab mode's export tables (issue 24): the robot commands and every button press as stored."""

from __future__ import annotations

from app.db.lab_models import LabCommand, LabPress
from app.export.columns import UTC, Col
from app.export.rows import column_rows

LAB_COMMANDS = [
    Col("command_id", "stable id of the command row", "lab_commands.id"),
    Col("uid", "the command id sent to the robot: s<session>e<episode>t<step>a<attempt>",
        "lab_commands.uid"),
    Col("session_id", "session", "lab_commands.session_id"),
    Col("episode_id", "episode of the step", "lab_commands.episode_id"),
    Col("t", "step index within the episode (steps.t)", "lab_commands.t"),
    Col("attempt", "1, or the retry's number after a failure", "lab_commands.attempt"),
    Col("action", "the robot's action key", "lab_commands.action"),
    Col("payload", "the command message as sent (docs/lab.md)", "lab_commands.payload"),
    Col("status", "pending | accepted | done | failed | cancelled", "lab_commands.status"),
    Col("reason", "the executor's reason of a failure", "lab_commands.reason"),
    Col("deliveries", "how often the command was sent (re-deliveries after reconnects)",
        "lab_commands.deliveries"),
    Col("created_at", "written to the outbox", "lab_commands.created_at", UTC),
    Col("sent_at", "first sent to the executor", "lab_commands.sent_at", UTC),
    Col("accepted_at", "the executor's accepted stored", "lab_commands.accepted_at", UTC),
    Col("finished_at", "done / failed stored", "lab_commands.finished_at", UTC),
    Col("device_id", "the executor's device token row", "lab_commands.device_id"),
]

LAB_PRESSES = [
    Col("press_id", "stable id of the press", "lab_presses.id"),
    Col("session_id", "session", "lab_presses.session_id"),
    Col("button", "accept (green) | reject (red)", "lab_presses.button"),
    Col("key", "the key the button box typed", "lab_presses.key"),
    Col("source", "console (button box on the console) | bridge (robot side)",
        "lab_presses.source"),
    Col("client_time", "the sender's clock at the press", "lab_presses.client_time",
        "ISO 8601 text as the sender sent it (client clock)"),
    Col("server_time", "arrival at the server", "lab_presses.server_time", UTC),
    Col("episode_id", "episode of the step judged (the robot action most recently finished)",
        "lab_presses.episode_id"),
    Col("t", "step judged (steps.t)", "lab_presses.t"),
    Col("attached", "open (the step's last open press is its explicit feedback) | closed "
        "(after the step was stored) | none (no robot action finished yet)",
        "lab_presses.attached"),
]

lab_commands_rows = column_rows(LabCommand, LAB_COMMANDS)
lab_presses_rows = column_rows(LabPress, LAB_PRESSES)
