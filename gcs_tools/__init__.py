"""Ground-station tools: command line, scripted missions, Rerun telemetry and replays."""
