"""Robots' zenoh logins: a pool of login slots, derived from one service secret.

zenoh reads its user-password dictionary and its access-control rules only when the hub's
session opens, and re-opening drops every connected robot for about half a second (what
they publish meanwhile is lost). So the hub's dictionary holds a fixed pool of ``slots``
logins, written once when it opens; a robot of a new mission is given a slot nobody held
in this pool's *generation*, and access control confines each slot to a key namespace of
its own (``mrcussp/hub/<user>/``, see :attr:`ZenohCredential.namespace`): the service
knows which slot a sample came from by its key, and maps the slot to its mission and robot.

A slot is held by one robot, once: released when its mission ends, it is never issued
again in this generation, so an agent of an ended mission cannot speak for a later one.
When no slot is held (no mission unfinished) the pool may start a new generation
(:meth:`Keyring.rotate`: new logins, the old ones refused at connect).

Logins are HMAC-SHA256 of the secret (a file of 32 random bytes, mode 0600, created on
first use beside the mission database by default) with the generation and the slot
number; the generation and who holds which slot are kept in a small file beside the
secret (``<secret>-slots.json``, mode 0600), so a restarted service gives the agents still
running the same logins.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import os
import secrets
from pathlib import Path

from schemas.missions import ZenohCredential

log = logging.getLogger("service.zenoh")

SLOTS = 4096  #: logins in the pool (the default caps allow 64 missions of 64 robots)


class SlotsExhausted(Exception):
    """Every slot of this generation has been issued; a new generation needs no mission
    unfinished."""


class Keyring:
    def __init__(self, secret: bytes, slots_file: Path | None = None, slots: int = SLOTS) -> None:
        if len(secret) < 16:
            raise ValueError("the zenoh credential secret must be at least 16 bytes")
        if slots < 1:
            raise ValueError("the hub needs at least one login slot")
        self._secret = secret
        self._file = slots_file
        self.slots = slots
        self.generation = secrets.token_hex(8)
        self._next = 0  #: slots 0 .. _next-1 were issued in this generation
        self._held: dict[tuple[str, str], int] = {}
        self.problem: str | None = None  #: why the slots file was set aside, if it was
        if slots_file is not None and slots_file.exists():
            try:
                self._read(slots_file)
            except ValueError as exc:  # a new generation: the agents still running need
                self.problem = str(exc)  # their missions' credentials again
                os.replace(slots_file, slots_file.with_name(slots_file.name + ".bad"))
                log.error("zenoh slots file set aside", extra={"why": self.problem})

    @classmethod
    def from_file(cls, path: str | Path, slots: int = SLOTS) -> Keyring:
        p = Path(path)
        if not p.exists():
            p.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as f:
                f.write(secrets.token_bytes(32))
        return cls(p.read_bytes(), p.with_name(p.name + "-slots.json"), slots)

    # -- the pool ----------------------------------------------------------------------------
    def _read(self, path: Path) -> None:
        try:
            doc = json.loads(path.read_text())
            gen, nxt = str(doc["generation"]), int(doc["next"])
            held = {(str(m), str(r)): int(k) for m, r, k in doc["held"]}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"unreadable zenoh slots file {path}: {exc}") from None
        if not 0 <= nxt <= self.slots or any(not 0 <= k < nxt for k in held.values()):
            raise ValueError(f"zenoh slots file {path} does not fit a pool of {self.slots}")
        self.generation, self._next, self._held = gen, nxt, held

    def _write(self) -> None:
        if self._file is None:
            return
        doc = {
            "generation": self.generation,
            "next": self._next,
            "held": [[m, r, k] for (m, r), k in sorted(self._held.items())],
        }
        tmp = self._file.with_name(self._file.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f)
        os.replace(tmp, self._file)

    def _mac(self, purpose: str, *parts: str) -> str:
        msg = "\0".join((purpose, *parts)).encode()
        return hmac.new(self._secret, msg, hashlib.sha256).hexdigest()

    def login(self, slot: int) -> tuple[str, str]:
        """``(user, password)`` of ``slot`` in this generation."""
        k = str(slot)
        user = "robot-" + self._mac("user", self.generation, k)[:20]
        return user, self._mac("password", self.generation, k)[:40]

    def logins(self) -> list[tuple[str, str]]:
        """Every login of the pool: the hub's dictionary."""
        return [self.login(k) for k in range(self.slots)]

    def room(self) -> int:
        """Slots never issued in this generation."""
        return self.slots - self._next

    @property
    def held(self) -> dict[tuple[str, str], int]:
        return dict(self._held)

    def credential(self, mission: str, robot: str) -> ZenohCredential:
        """``robot`` of ``mission``'s login: its slot's, issuing the next free slot to a
        robot that holds none. Raises :class:`SlotsExhausted`."""
        k = self._held.get((mission, robot))
        if k is None:
            if self._next >= self.slots:
                raise SlotsExhausted(
                    f"all {self.slots} zenoh login slots of this generation are issued;"
                    " a new generation starts when no mission is unfinished"
                )
            k, self._next = self._next, self._next + 1
            self._held[(mission, robot)] = k
            self._write()
        user, password = self.login(k)
        return ZenohCredential(mission=mission, robot=robot, user=user, password=password)

    def retain(self, robots: set[tuple[str, str]]) -> None:
        """Release the slots of every robot not in ``robots`` (for good, this generation)."""
        gone = [p for p in self._held if p not in robots]
        for p in gone:
            del self._held[p]
        if gone:
            self._write()

    def rotate(self) -> bool:
        """A new generation (new logins) when no slot is held and one was issued."""
        if self._held or self._next == 0:
            return False
        self.generation, self._next = secrets.token_hex(8), 0
        self._write()
        return True
