"""What an account's username and password must be (issue 20): checked wherever one is set.

``12345678`` and eight spaces were accepted, and an empty username made an account the CLI could
not delete. Now: a username of 1-64 letters, digits, ``_ . @ -``; a password of at least 12
characters that is not blank, not the username, not one character repeated and not in a small
list of the most common long passwords (those a guessing attack tries first).
"""

from __future__ import annotations

import re

MIN_LENGTH = 12
USERNAME = re.compile(r"[A-Za-z0-9_.@\-]{1,64}")
COMMON = frozenset({
    "123456789012", "1234567890123", "12345678901234", "123456789123", "111111111111",
    "000000000000", "123123123123", "121212121212", "112233445566", "qwertyuiopas",
    "qwertyuiop12", "qwertyuiop123", "qwerty123456", "1q2w3e4r5t6y", "1qaz2wsx3edc",
    "asdfghjkl123", "zxcvbnm12345", "password1234", "password12345", "password123456",
    "passwordpassword", "password!123", "p@ssw0rd1234", "passw0rd1234", "administrator",
    "administrator1", "admin1234567", "adminadmin12", "changeme1234", "letmein12345",
    "welcome12345", "welcome123456", "iloveyou1234", "sunshine1234", "football1234",
    "baseball1234", "princess1234", "superman1234", "monkey123456", "dragon123456",
    "trustno1trustno1", "abcdefghijkl", "abcd12345678", "abc123456789", "aaaaaaaaaaaa",
})


def username_problem(username: str) -> str | None:
    """Why `username` cannot name an account (None: it can)."""
    if not USERNAME.fullmatch(username or ""):
        return "a username has 1-64 letters, digits, _ . @ or - (no spaces)"
    return None


def password_problem(password: str, username: str = "") -> str | None:
    """Why `password` is refused (None: accepted); the text says what is allowed."""
    if len(password) < MIN_LENGTH:
        return f"a password needs at least {MIN_LENGTH} characters"
    if not password.strip() or len(set(password)) == 1:
        return "a password must not be blank or one character repeated"
    if password.lower() in COMMON:
        return "this password is among the most common ones; choose another"
    if username and password.lower() == username.lower():
        return "a password must differ from the username"
    return None
