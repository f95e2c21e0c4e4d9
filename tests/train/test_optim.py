import torch

from dvao.train.optim import Lookahead, ranger


def test_lookahead_matches_hand_computation():
    # SGD(lr=0.1) on f(w) = w²/2 (gradient w): fast steps multiply w by 0.9; every k=2 steps
    # slow ← slow + 0.5 (fast − slow) and fast ← slow.
    w = torch.nn.Parameter(torch.tensor([1.0]))
    opt = Lookahead(torch.optim.SGD([w], lr=0.1), k=2, alpha=0.5)
    slow, fast = 1.0, 1.0
    for step in range(1, 7):
        opt.zero_grad()
        (0.5 * w**2).sum().backward()
        opt.step()
        fast *= 0.9
        if step % 2 == 0:
            slow = slow + 0.5 * (fast - slow)
            fast = slow
        assert abs(w.item() - fast) < 1e-6


def test_lookahead_state_round_trip_continues_identically():
    torch.manual_seed(0)
    target = torch.randn(5)

    def run(steps, opt_state=None, w0=None):
        w = torch.nn.Parameter(torch.zeros(5) if w0 is None else w0.clone())
        opt = ranger([w], lr=0.05, k=3)
        if opt_state is not None:
            opt.load_state_dict(opt_state)
        for _ in range(steps):
            opt.zero_grad()
            ((w - target) ** 2).sum().backward()
            opt.step()
        return w.detach(), opt.state_dict()

    straight, _ = run(10)
    half, state = run(5)
    resumed, _ = run(5, state, half)
    assert torch.equal(straight, resumed)
    assert state["counter"] == 5 and state["k"] == 3
