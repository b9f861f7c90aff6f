"""Shared fixtures of the real-robot backend tests (fixture files: see fixtures/SOURCES.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="session")
def arcos_vectors() -> dict[str, dict]:
    """arcos_test_vectors.json keyed by name."""
    items = json.loads((FIXTURES / "arcos_test_vectors.json").read_text())
    return {v["name"]: v for v in items}


@pytest.fixture(scope="session")
def cola_a_scan() -> bytes:
    """The streamed CoLa-A sSN LMDscandata telegram (STX/ETX stripped)."""
    return (FIXTURES / "lms1xx_colaA_sSN_LMDscandata_541pts.txt").read_bytes().rstrip(b"\r\n")


@pytest.fixture(scope="session")
def cola_a_scan_name_time() -> bytes:
    """The polled CoLa-A sRA LMDscandata reply with name and time blocks."""
    path = FIXTURES / "lms111_colaA_sRA_LMDscandata_541pts_name_time.txt"
    return path.read_bytes().rstrip(b"\r\n")


@pytest.fixture(scope="session")
def cola_b_frame() -> bytes:
    """The whole CoLa-B sSN LMDscandata frame (marker, length, payload, checksum)."""
    text = (FIXTURES / "sick_scan_xd_test_server_lms511_colaB_scan.hex").read_text()
    return bytes.fromhex("".join(text.split()))
