"""A throwaway PostgreSQL server for the tests: ``initdb`` and ``pg_ctl`` on a free local port.

``initdb`` refuses to run as root, so as root the server runs as the unprivileged ``postgres``
user (``runuser``); otherwise as the current user. The data folder, the socket and the log live
in a temporary folder that :meth:`Server.stop` removes. No PostgreSQL installed is an error
naming what is missing, never a skip: the multi-worker test is part of the suite.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

__all__ = ["Server", "find_binary"]

_SEARCH = ("/usr/local/bin", "/usr/lib/postgresql/*/bin", "/usr/local/pgsql/bin")


def find_binary(name: str) -> str | None:
    """``name`` (initdb, pg_ctl) on PATH or in the usual PostgreSQL folders (newest version)."""
    found = shutil.which(name)
    if found:
        return found
    for pattern in _SEARCH:
        for folder in sorted(glob.glob(pattern), reverse=True):
            path = Path(folder) / name
            if path.is_file() and os.access(path, os.X_OK):
                return str(path)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``Server().start()`` runs a fresh cluster with a database ``optuna``; :attr:`url` is its
    SQLAlchemy URL, :meth:`stop` ends it and removes its files. ``RuntimeError`` naming what is
    missing or what failed (with the server's log)."""

    def __init__(self, database: str = "optuna") -> None:
        self.database = database
        self.port = _free_port()
        self.folder: Path | None = None

    @property
    def url(self) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{self.database}"

    def _as_user(self) -> list[str]:
        if os.geteuid() != 0:
            return []
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            raise RuntimeError("the tests run as root and initdb refuses root, but there is no 'postgres' user "
                               "to run the server as (useradd postgres)") from None
        runuser = shutil.which("runuser")
        if runuser is None:
            raise RuntimeError("the tests run as root and need runuser to start PostgreSQL as 'postgres'")
        return [runuser, "-u", "postgres", "--"]

    def _run(self, *cmd: str) -> None:
        done = subprocess.run([*self._as_user(), *cmd], capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            log = ""
            if self.folder is not None and (self.folder / "server.log").is_file():
                log = (self.folder / "server.log").read_text(encoding="utf-8")[-2000:]
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()} {log}")

    def start(self) -> Server:
        initdb, pg_ctl = find_binary("initdb"), find_binary("pg_ctl")
        if initdb is None or pg_ctl is None:
            raise RuntimeError("PostgreSQL is not installed (no initdb/pg_ctl on PATH or in /usr/lib/postgresql/*/bin): "
                               "the multi-worker optimisation test needs it (apt-get install postgresql)")
        self.folder = Path(tempfile.mkdtemp(prefix="maglev-pg-"))
        if os.geteuid() == 0:
            entry = pwd.getpwnam("postgres")
            os.chown(self.folder, entry.pw_uid, entry.pw_gid)
        data = self.folder / "data"
        self._run(initdb, "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync")
        options = f"-p {self.port} -k {self.folder} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._run(pg_ctl, "-D", str(data), "-l", str(self.folder / "server.log"), "-w", "-t", "60", "-o", options, "start")
        import psycopg

        with psycopg.connect(host="127.0.0.1", port=self.port, user="postgres", dbname="postgres", autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{self.database}"')
        return self

    def stop(self) -> None:
        if self.folder is None:
            return
        pg_ctl = find_binary("pg_ctl")
        data = self.folder / "data"
        if pg_ctl and (data / "postmaster.pid").exists():
            subprocess.run([*self._as_user(), pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"],
                           capture_output=True, timeout=60)
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder = None
