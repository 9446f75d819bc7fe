"""What each ``tiltlog`` command does end to end: load the inputs, call the domain, hand the results to
:mod:`tiltlog.render`, write the outputs atomically. One module per command, each with its ``*_command``
function (``fuse.fuse_command``, ...) that :mod:`tiltlog.cli` calls after parsing the options;
:mod:`tiltlog.commands.session` holds what they share (warnings once, loading a log, the outputs check)."""
