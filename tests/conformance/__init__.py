"""Test FMUs in C that the suite builds itself (README.md here)."""
