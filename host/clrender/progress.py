"""Progress bars on stderr (tqdm), shown only once work takes a moment."""

import sys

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
