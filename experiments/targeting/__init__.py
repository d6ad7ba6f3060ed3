"""The finite-burn targeter's reproduction (NASA TM-X-66180 Table I), reports and campaigns."""
