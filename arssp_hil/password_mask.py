"""A results database password is never shown or written: `masked(text)` hides it in a database URL
as given (parsable or not), `masked_tree` in a profile written to disk or printed."""

from __future__ import annotations


def split_userinfo(rest: str) -> tuple[str | None, str]:
    """(userinfo or None, the rest after it) of a URL's part after `scheme://`: the userinfo ends at
    the last `@` of all, so a password may hold `@`, `:`, `/` and `?` unescaped (an `@` in the query
    is written %40)."""
    at = rest.rfind("@")
    return (rest[:at], rest[at + 1:]) if at >= 0 else (None, rest)


def masked(text: str) -> str:
    """`text` (a database URL as given, parsable or not) with the password between `user:` and the
    userinfo's last `@` replaced by `***`; text without one unchanged."""
    scheme, sep, rest = str(text).partition("://")
    if not sep:
        return str(text)
    userinfo, hostpart = split_userinfo(rest)
    if userinfo is None or ":" not in userinfo:
        return str(text)
    return f"{scheme}://{userinfo.partition(':')[0]}:***@{hostpart}"


def masked_tree(tree: dict) -> dict:
    """A copy of profile `tree` with `results_db:`'s password masked (what is written or shown of it)."""
    if isinstance(tree.get("results_db"), str):
        return {**tree, "results_db": masked(tree["results_db"])}
    return tree
