"""The viewer as a user runs it, and the system's Chromium driving it (for tests/test_viewer.py and
bench/viewer.py): `pg-motion-view` in a process of its own on a free port, and a headless Chromium
through chromedriver, both from Debian's packages (no browser download)."""

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time

CHROMIUM = os.environ.get("PGM_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("PGM_CHROMEDRIVER", "/usr/bin/chromedriver")
ADDRESS = re.compile(r"pg_motion viewer on (http://\S+/)")


def chromium_missing():
    """Why no browser test can run here, or None."""
    for path in (CHROMIUM, CHROMEDRIVER):
        if not (os.path.isfile(path) and os.access(path, os.X_OK)) and shutil.which(path) is None:
            return f"{path} is not installed (apt-get install chromium chromium-driver; tools/setup.sh does)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed in this Python environment"
    return None


@contextlib.contextmanager
def chromium(width=1400, height=1000):
    """A headless Chromium, WebGL drawn by SwiftShader (no GPU needed)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", f"--window-size={width},{height}",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def start_viewer(dsn, *args, env=None):
    """Starts `python -m pg_motion.viewer DSN --port 0 ARGS`; returns the process and the address
    it printed once it listens."""
    proc = subprocess.Popen([sys.executable, "-m", "pg_motion.viewer", dsn, "--port", "0", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        found = ADDRESS.search(line)
        if found:
            return proc, found.group(1)
    proc.kill()
    raise RuntimeError(f"the viewer did not start: {proc.stderr.read()}")


def stop_viewer(proc, timeout=15):
    """Ctrl-C, as a user stops it; returns its exit code and what it wrote to stderr."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return None, err
    return proc.returncode, err


def wait_for(driver, script, timeout=30, interval=0.05):
    """Polls a JavaScript expression until it is truthy; returns its value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = driver.execute_script(f"return ({script});")
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"the page never made {script} true; its console: {driver.get_log('browser')}")


def open_page(driver, url):
    """Loads a page of the viewer anew and waits until it has drawn (window.pgm.ready)."""
    driver.get("about:blank")
    driver.get(url)
    wait_for_page(driver)


def wait_for_page(driver, timeout=30):
    """Waits until the page of the address shown has drawn what it shows."""
    wait_for(driver, "window.pgm && window.pgm.ready && window.pgm.readyHash === location.hash", timeout)


# Pixels of a canvas far from the page's background: the figure's bones and joints (the floor's
# grid is within 200 of it), counted in the browser.
FIGURE_PIXELS = """
const c = arguments[0], [r, g, b] = window.pgm.background;
const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
let n = 0;
for (let i = 0; i < d.length; i += 4) {
  if (Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) > 200) n++;
}
return n;
"""
