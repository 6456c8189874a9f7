"""Studies: experiments built on the simulator — several laws side by side against the offline
optimum (:mod:`.compare`, :mod:`.optimum`), fair tuning (:mod:`.tuning`), sweeps over any
scenario field and seeds (:mod:`.sweep`, :mod:`.monte_carlo`), and the paper's experiments
(:mod:`.reproduce`)."""
