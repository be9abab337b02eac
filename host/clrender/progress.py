"""Progress bars on stderr (tqdm), shown only once work takes a moment."""

import contextlib
import sys
import threading

DELAY_S = 0.5
MIN_INTERVAL_S = 0.1        # tqdm's default redraw interval


def progress_bar(total, desc, unit, enabled=True):
    """A tqdm bar over `total` units (floats allowed: a pass advances by the
    fraction of the image done), or a counter where `total` is None (a render
    that stops at an error or a time); its postfix says what else is known
    (the estimated error); a no-op when disabled."""
    from tqdm import tqdm
    bar_format = ("{desc}: {n:.4g} {unit} [{elapsed}]{postfix}" if total is None else
                  "{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} {unit} [{elapsed}<{remaining}]{postfix}")
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, delay=DELAY_S,
                mininterval=MIN_INTERVAL_S,
                file=sys.stderr, dynamic_ncols=True, leave=False, bar_format=bar_format)


# Set by the command line (not --quiet): the loading stages show their own bars.
stages_enabled = False


@contextlib.contextmanager
def stage(desc):
    """A bar for a step that reports no progress of its own (reading an OBJ,
    building a BVH): it appears once the step has taken DELAY_S and shows
    the time spent, so a long wait says what it is waiting for."""
    if not stages_enabled:
        yield
        return
    from tqdm import tqdm
    done = threading.Event()

    def show():
        if done.wait(DELAY_S):
            return
        with tqdm(total=None, desc=desc, file=sys.stderr, leave=False, bar_format="{desc} [{elapsed}]") as bar:
            while not done.wait(MIN_INTERVAL_S * 2):
                bar.refresh()
    thread = threading.Thread(target=show, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
