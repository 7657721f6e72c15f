"""Session folders: layout, writer, reader, repair and verify."""

from saeda_collect.session.reader import Session
from saeda_collect.session.repair import RepairReport, repair
from saeda_collect.session.verify import verify
from saeda_collect.session.writer import SessionWriter

__all__ = ["RepairReport", "Session", "SessionWriter", "repair", "verify"]
