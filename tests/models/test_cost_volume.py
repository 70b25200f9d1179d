import pytest
import torch

from lightstereo.models.cost_volume import band_index, correlation_volume, correlation_volume_naive


@pytest.mark.parametrize("shape,num_disp", [
    ((2, 8, 5, 24), 12),   # D divides W
    ((1, 24, 4, 13), 5),   # D does not divide W
    ((2, 3, 3, 7), 16),    # D larger than W: the far candidates are all zero
    ((1, 16, 6, 40), 48),
    ((3, 4, 2, 1), 12),    # one column: only d = 0 exists
    ((3, 24, 3, 16), 48),  # a 64-pixel-wide input at 1/4 resolution, batch 3
])
def test_vectorised_equals_naive_loop(shape, num_disp):
    g = torch.Generator().manual_seed(0)
    left = torch.randn(*shape, generator=g)
    right = torch.randn(*shape, generator=g)
    fast = correlation_volume(left, right, num_disp)
    slow = correlation_volume_naive(left, right, num_disp)
    assert fast.shape == (shape[0], num_disp, shape[2], shape[3])
    torch.testing.assert_close(fast, slow, atol=1e-6, rtol=1e-5)


def test_definition_on_a_hand_made_example():
    # One channel, one row: C[d, x] = l[x] * r[x - d].
    left = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 1, 1, 4)
    right = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 1, 1, 4)
    vol = correlation_volume(left, right, 3)[0, :, 0]
    expected = torch.tensor([[10.0, 40.0, 90.0, 160.0],
                             [0.0, 20.0, 60.0, 120.0],
                             [0.0, 0.0, 30.0, 80.0]])
    torch.testing.assert_close(vol, expected)


def test_band_index_by_hand():
    # W = 3, D = 2: tiles {0, 1} and {2}; each tile's block is D x 2D = 2 x 4 (8 entries), its window the
    # right-image columns [(i - 1) D, (i + 1) D). x = 0, d = 1 reads column -1: the zero tile (entry 1).
    index = band_index(3, 2)
    assert index.tolist() == [0 * 4 + 2, 0 * 4 + 1,  # x = 0: right columns 0, -1 at window entries 2, 1
                              1 * 4 + 3, 1 * 4 + 2,  # x = 1: columns 1, 0
                              8 + 0 * 4 + 2, 8 + 0 * 4 + 1]  # x = 2, tile 1: columns 2, 1 at entries 2, 1


@pytest.mark.parametrize("width", [9, 4, 13])  # 4 < D: one tile; 13: a last tile with one column
def test_gradients_match_naive(width):
    g = torch.Generator().manual_seed(1)
    left = torch.randn(2, 4, 3, width, generator=g).requires_grad_()
    right = torch.randn(2, 4, 3, width, generator=g).requires_grad_()
    w = torch.randn(2, 6, 3, width, generator=g)
    (correlation_volume(left, right, 6) * w).sum().backward()
    g_fast = left.grad.clone(), right.grad.clone()
    left.grad = right.grad = None
    (correlation_volume_naive(left, right, 6) * w).sum().backward()
    torch.testing.assert_close(g_fast[0], left.grad)
    torch.testing.assert_close(g_fast[1], right.grad)


def test_rejects_mismatched_features():
    with pytest.raises(ValueError, match="equal 4-D shapes"):
        correlation_volume(torch.zeros(1, 2, 3, 4), torch.zeros(1, 2, 3, 5), 2)
