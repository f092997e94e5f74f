import pytest


@pytest.fixture(autouse=True)
def one_torch_thread():
    """SB3's toy models run many times slower with torch threads fighting over shared cores."""
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
