# The firmware-style Jetson example (see README.md in this folder). Filled in by the control issue.
