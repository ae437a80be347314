"""``rdht studio``: an interactive tuning page served on 127.0.0.1 (:mod:`.server`) over the
library's own computations (:mod:`.session`); the page (``static/``) only draws."""

__all__ = ["server", "session"]
