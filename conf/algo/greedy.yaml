# Rule-based dispatcher (beyond the paper): fly passengers home, fetch waiting ones, charge when low
name: greedy
actor: greedy
critic: none
