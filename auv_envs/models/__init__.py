"""Plant models: pure numpy/scipy, no gymnasium."""
