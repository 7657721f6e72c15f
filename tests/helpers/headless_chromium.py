"""Debian's headless Chromium under chromedriver, as the web pad's test and
tools/make_screenshots.py drive it: a new empty profile, no background connections."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


@contextmanager
def headless_chromium(*extra_flags: str) -> Iterator[webdriver.Chrome]:
    """A Chromium driver with FLAGS and `extra_flags` (a window size, say), its profile
    removed and the browser quit after."""
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    with tempfile.TemporaryDirectory(prefix="saeda-chromium-") as profile:
        for flag in (*FLAGS, f"--user-data-dir={profile}", *extra_flags):
            options.add_argument(flag)
        driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"))
        try:
            yield driver
        finally:
            driver.quit()
