"""Plant and sensor models of fmurig: pure physics modules plus their FMU classes."""
