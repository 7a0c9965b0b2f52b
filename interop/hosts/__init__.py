"""FMUs in third-party hosts: the exercise, the host runners, the hosts table and the exit-status count."""
