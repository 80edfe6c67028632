"""The shape every refused request answers with."""

from typing import Any


def assert_error(response: Any, status: int, code: str) -> dict[str, Any]:
    """Assert ``status`` and a ``{"error": {"code", "message", ...}}`` body; return the error."""
    assert response.status_code == status, response.text
    body = response.json()
    assert set(body) == {"error"}
    assert body["error"]["code"] == code
    assert isinstance(body["error"]["message"], str) and body["error"]["message"]
    error: dict[str, Any] = body["error"]
    return error


def assert_unstorable(response: Any, field: str) -> None:
    """Assert the 422 refusing text the database cannot store, naming ``field``."""
    error = assert_error(response, 422, "validation_error")
    assert error["field"] == field
    assert "contains a NUL character, which cannot be stored" in error["message"]
