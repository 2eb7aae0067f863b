"""The flow's refusals: a submission the server refuses (4xx) and one for a page not current."""

from __future__ import annotations

GENERIC_REFUSAL = "This answer could not be used. Please check the page and try again."


class FlowError(Exception):
    """A submission the server refuses (4xx): nothing was stored."""

    def __init__(self, status: int, message: str, detail: dict | None = None,
                 say: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message  # technical: the JSON API and the log
        self.detail = detail or {}
        self.say = say  # a plain sentence for the participant's page (None: the generic one)

    @property
    def participant_text(self) -> str:
        """What the HTML page shows: a plain sentence, never action keys or field names."""
        return self.say or GENERIC_REFUSAL


class StaleSubmission(Exception):
    """A POST for a page that is not the current one: the caller shows the current page."""
