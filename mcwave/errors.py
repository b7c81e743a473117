"""Exceptions a user can act on. The CLI turns each into one line and exit code 2."""
import unicodedata

MESSAGE_LIMIT = 400   # characters of an error line after "mcwave: error: "


class McwaveError(Exception):
    """Base class: the message is the whole story, printed as one line."""


class SceneError(McwaveError):
    """A scene is malformed or asks for something impossible; the message names the key."""


class RunError(McwaveError):
    """A run could not go on (non-finite values, a failed rank, an output problem)."""


def _escape(ch):
    if ch in "\n\t\r":
        return {"\n": "\\n", "\t": "\\t", "\r": "\\r"}[ch]
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def is_control(ch):
    """Control characters and line or paragraph separators: what must not reach a terminal raw."""
    return unicodedata.category(ch) in ("Cc", "Zl", "Zp")


def printable(text):
    """`text` with every control character (newlines included) escaped, Python style."""
    text = str(text)
    if not any(is_control(ch) for ch in text):
        return text
    return "".join(_escape(ch) if is_control(ch) else ch for ch in text)


def one_line(text, limit=MESSAGE_LIMIT):
    """An error message fit for one terminal line: control characters escaped, and cut in
    the middle to at most `limit` characters (the start names the file and key, the end
    says what is wrong; both are kept)."""
    text = printable(text).strip()
    if len(text) <= limit:
        return text
    cut = " [...] "
    head = (limit - len(cut)) * 2 // 3
    tail = limit - len(cut) - head
    return text[:head] + cut + text[len(text) - tail:]


def shorten(text, limit=60):
    """A value quoted inside a message: escaped, and cut to `limit` characters."""
    text = printable(text)
    return text if len(text) <= limit else text[:limit - 3] + "..."
