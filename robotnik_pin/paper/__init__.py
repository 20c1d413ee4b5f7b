"""The paper: its 102-variable formulation, its rank analysis, its cases A-D."""
