"""What each ``tiltlog`` command does end to end: load the inputs, call the domain, hand the results to
:mod:`tiltlog.render`, write the outputs atomically. :mod:`tiltlog.cli` only declares the options and calls these."""
