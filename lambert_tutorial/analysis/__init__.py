"""Reading finished runs back: their curves and evaluations, the compare table, and the paper's claims checked with
intervals."""
